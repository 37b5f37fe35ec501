"""towcable_env: the towed cable-body model and the CableRendezvous-v0 Gymnasium environment."""
