"""pst.policies"""
