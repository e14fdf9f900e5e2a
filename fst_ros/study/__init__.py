"""Parameter studies that reproduce Kuo, Huang & Chen's tables and figures (``fst-study``)."""
