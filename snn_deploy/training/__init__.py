"""Training SpikeCloudNet: recipes, the encoded-frame dataset and augmentation, targets, the loss
L_SC (Eq. 5) and the (optionally distributed) train loop."""
