//! Reading and writing mesh files from and to bytes.
