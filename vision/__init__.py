"""jawgauge.vision"""
