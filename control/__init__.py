"""jawgauge.control"""
