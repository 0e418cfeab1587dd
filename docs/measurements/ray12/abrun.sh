cd /work/wt-ray
for i in 7 8 9 10 11 12; do
  PYTHONPATH=/tmp/pre-ray2 python3 /tmp/ray2/ab.py 256 2 2>/dev/null | tail -1 > /tmp/ray2/ab_old_$i.json
  PYTHONPATH=/work/wt-ray python3 /tmp/ray2/ab.py 256 2 2>/dev/null | tail -1 > /tmp/ray2/ab_new_$i.json
done
echo finished
