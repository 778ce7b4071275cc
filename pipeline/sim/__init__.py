"""SAPIEN simulation: the one module that owns SAPIEN scenes, cameras, lights, articulations and their clean-up.

Rendering (`pipeline.render`), the asset checks (`pipeline.assets.sim_checks`) and the figures (`pipeline.report`)
all go through `pipeline.sim.sapien_scene`; a later manipulation benchmark builds its physics scene there too.
"""
