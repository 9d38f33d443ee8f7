"""dualcross: a reproducibility pipeline for DualCross (Man, Gui, Wang, IROS 2023)."""
