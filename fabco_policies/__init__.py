"""FABCO's learning side (torch): the FABCO math as pure functions (``feasibility``,
``ensembling``), the robot's dynamics models and the feasibility estimator (``dynamics``,
``robot_prior``, ``online``), and the action-chunking policy (``policy``,
``policy_training``, ``evaluation``)."""
