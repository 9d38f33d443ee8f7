"""The ten nuScenes detection classes (stdlib-only: the config validator imports it)."""

DETECTION_CLASSES = ("car", "truck", "bus", "trailer", "construction_vehicle", "pedestrian", "motorcycle",
                     "bicycle", "traffic_cone", "barrier")
