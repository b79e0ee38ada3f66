"""Every fitted model: plane models, camera models, DLT. No I/O, no global state."""
