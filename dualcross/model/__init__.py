"""The DualCross network parts: lift (frustum geometry), splat (voxel pooling), camera encoders,
BEV decoder, domain discriminators and the network that chains them."""
