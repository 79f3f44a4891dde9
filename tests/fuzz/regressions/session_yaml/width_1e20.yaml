camera: {width: 1e20, height: 480, fx: 500, fy: 500, cx: 320, cy: 240}
