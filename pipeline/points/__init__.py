"""Per-object point clouds: the SamplePoints stage's function (`object_points.sample_object`)."""
