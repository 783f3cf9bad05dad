"""FABCO's learning inside LeRobot: two policy plugins for ``lerobot-train`` / ``lerobot-eval``.

LeRobot's scripts import the installed ``lerobot_policy_fabco`` distribution (``plugins/``)
by its name, which imports the two ``configuration_*`` modules;
``--policy.discover_packages_path=fabco_policies.lerobot_plugin`` makes LeRobot import this
package and each of its modules. Either registers

- ``--policy.type=fabco_chunking``: FABCO's chunking policy (:mod:`.configuration_fabco_chunking`,
  :mod:`.modeling_fabco_chunking`, :mod:`.processor_fabco_chunking`), and
- ``--policy.type=act_fpl``: LeRobot's ACT with the feasibility-weighted L1 loss
  (:mod:`.configuration_act_fpl`, :mod:`.modeling_act_fpl`, :mod:`.processor_act_fpl`).

LeRobot's factory resolves a third-party policy by naming convention: the registered
``<X>Config`` lives in a ``configuration_*`` module, ``<X>Policy`` in the sibling ``modeling_*``
module and ``make_<type>_pre_post_processors`` in the sibling ``processor_*`` module (it
rewrites the config's module path). A subpackage satisfies that as well as a top-level package,
so the plugin lives here, beside the network and loss it reuses. This ``__init__`` imports
nothing, so ``import fabco_policies`` never imports LeRobot's policy stack.
"""
