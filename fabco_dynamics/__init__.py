"""The robot's learned dynamics (torch): the inverse and forward models and the feasibility
estimator built on them (``networks``, ``models``), their training (``training``),
held-out evaluation (``held_out``, ``evaluation``, ``arm_sets``, ``executed_motions``),
online use during a demonstration (``online``) and active robot data (``active_data``)."""
