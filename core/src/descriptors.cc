// TODO: implemented by its owner
