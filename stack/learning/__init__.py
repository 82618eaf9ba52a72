"""Learning: training ROT and GC, fine-tuning GC on physics trials."""
