"""The templates of the paper: AD vertical hopper, SLIP, fore-aft AD monopod."""
