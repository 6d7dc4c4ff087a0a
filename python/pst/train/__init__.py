"""pst.train"""
