"""robot_host"""
