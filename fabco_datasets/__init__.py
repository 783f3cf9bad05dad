"""FABCO datasets in LeRobot v3.0 format: the schema and sidecar (``schema``), writing and
reading (``writer``, ``episodes``), robot data and demonstration sessions (``robot_data``,
``session``), validation, the Hub (``hub``), figures, and the end-to-end steps the CLIs
run (``workflows``)."""
