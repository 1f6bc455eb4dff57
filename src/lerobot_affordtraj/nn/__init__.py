"""Pure torch modules (no LeRobot policy plumbing): observation encoders and the conditional U-Net."""
