"""End-to-end steps that join envs, demonstrators, datasets and models, and the CLIs that run
them: demonstration sessions with feedback (``recording``), robot data -> dynamics models,
dataset -> policy, policy -> evaluation (``workflows``), and ``fabco-train`` (``train_cli``),
``fabco-eval`` (``eval_cli``), ``fabco-dataset`` (``dataset_cli``)."""
