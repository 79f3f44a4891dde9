format: redwood
depth_scale: 1000
