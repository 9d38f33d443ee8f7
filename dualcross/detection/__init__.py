"""3D object detection: labels from the annotations, nuScenes submissions, the devkit's evaluation."""
