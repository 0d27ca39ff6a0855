"""planning_host"""
