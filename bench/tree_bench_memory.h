// tree_bench --memory: heap bytes per sample and per frame of the frame tree and of
// tf2::BufferCore at 10,000 frames x 100 samples (glibc's mallinfo2, deltas).
#ifndef FRAMETREE_BENCH_TREE_BENCH_MEMORY_H_
#define FRAMETREE_BENCH_TREE_BENCH_MEMORY_H_

namespace frametree::tree_bench {

// Prints one line per configuration (bench/load/report.py parses them); returns the exit code.
int RunMemory();

}  // namespace frametree::tree_bench

#endif  // FRAMETREE_BENCH_TREE_BENCH_MEMORY_H_
