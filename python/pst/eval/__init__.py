"""pst.eval"""
