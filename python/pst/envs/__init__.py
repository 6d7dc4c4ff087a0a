"""pst.envs"""
