"""Steps, tasks, expectations and questions above the clips of a dynamic graph (issue 19)."""
