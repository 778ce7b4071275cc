"""The manipulation benchmark (docs/conventions.md §11): episode outcome from a part's recorded progress. The scene,
the Franka Panda, the policies and the stage are not built yet (see the issue's notes)."""
