"""FABCO datasets in LeRobot v3.0 format, torch-free: the schema and sidecar (``schema``),
writing and reading (``writer``, ``episodes``), robot data recordings
(``robot_recording``), validation, and the feedback figure of an episode
(``feedback_figure``)."""
