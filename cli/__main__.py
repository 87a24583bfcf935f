"""`python -m rsk.cli ...`: the rsk command, for launchers that take a module (torchrun -m rsk.cli train ...)."""
from rsk.cli.launch import main

main()
