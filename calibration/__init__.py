"""jawgauge.calibration"""
