"""Learning from interaction (docs/conventions.md §12): the trials a Where2act-style baseline learns from, each a
contact point on the observed cloud, a gripper orientation and a pull or push primitive executed by the episodes'
Franka controller in SAPIEN, labelled by whether the part moved as intended.

- `trial_label`: the label of one trial from what the simulation measured (Where2act's rule);
- `primitives`: an action (point, approach, forward, primitive) as a `Plan` the control loop follows, and the
  sampling of actions on an observed cloud;
- `trial`: one trial in physics, from the object folder to its labelled record.
"""
