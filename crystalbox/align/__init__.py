"""crystalbox.align"""
