"""The action-chunking policy (torch): the network (``policy``), temporal ensembling
(``ensembling``), the FPL loss (``fpl_loss``), training (``training``), evaluation in the env
(``evaluation``), rollouts of the learned models and start suggestions (``model_rollouts``,
``start_suggestions``, ``rollout_plots``) and the LeRobot plugins (``lerobot_plugin``)."""
