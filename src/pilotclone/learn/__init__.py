"""Learning layer: behaviour cloning (and, later, the DAgger family and transfer)."""
