"""crystalbox.calibrate"""
