"""FABCO datasets in LeRobot v3.0 format: the schema and sidecar (``schema``), writing and
reading (``writer``, ``episodes``), robot data (``robot_data``), validation, the Hub
(``hub``) and figures of datasets (``plots``)."""
