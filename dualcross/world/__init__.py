"""The synthetic multi-domain driving world, written in the nuScenes and Lyft formats."""
