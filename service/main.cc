int main() { return 1; }  // wentwrongd: to come.
