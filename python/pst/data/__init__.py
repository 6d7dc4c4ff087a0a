"""pst.data"""
