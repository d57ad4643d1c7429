"""Energy Policy networks: observation encoders, the decoder-only transformer and action heads."""
