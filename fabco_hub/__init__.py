"""The Hugging Face Hub in one place: the bounded, retrying HTTP client and the revision
check (``http``), dataset transfer (``datasets``, torch-free), and model checkpoints and
their transfer (``checkpoint``, ``models``, torch)."""
