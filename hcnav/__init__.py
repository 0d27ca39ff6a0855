"""hcnav"""
