# the trial's inference arms (sourced by mini.sh and arms2.sh): name -> `sphpose infer` --set arguments
declare -A ARMS=(
  [base]=""
  [twin_noflip]="--set model.twin_check=true --set model.hypothesis_flips=0"
  [twin]="--set model.twin_check=true"
  [icp]="--set model.icp=true"
  [icp_twin]="--set model.icp=true --set model.twin_check=true"
  [verified]="--set model.hypotheses=10 --set model.icp=true"
)
