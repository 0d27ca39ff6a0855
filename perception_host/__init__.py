"""perception_host"""
