"""Robot models, IK retargeting, the motion library and its checks and exports."""
