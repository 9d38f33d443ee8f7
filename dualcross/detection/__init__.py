"""3D object detection: labels from the annotations, the centre-heatmap head and the detection
network (model.py), MonoDistill's terms (distill.py), nuScenes submissions and the devkit's
evaluation (evaluate.py, run_eval.py)."""
