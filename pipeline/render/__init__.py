"""SAPIEN rendering: one scene per process, randomised views (joints, camera, light), RGB / depth / link ids."""
