"""The data layer: the only package that talks to nuscenes-devkit and lyft-dataset-sdk."""
