"""FABCO's feasibility maths, numpy only: the step scores, weights and haptic PWM of the
paper (``scores``), the robot prior of the floating tool point (``robot_prior``), and the
arm's kinematic chain, placement and kinematic estimator (``arm_chain``, ``arm_placement``,
``arm_scores``, ``arm_kinematics``)."""
