"""The people's side of FABCO, without torch: simulated subjects (``simulated``), scripted
feasible demonstrations (``scripted``), haptic devices (``haptics``) and pose sources
such as replay files and Lab Streaming Layer streams (``pose_sources``)."""
